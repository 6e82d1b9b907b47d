"""deckmark.reports"""
