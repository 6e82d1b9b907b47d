"""deckmark.families"""
